"""Batched physics backends behind one protocol (`darlei.sim.base.BatchedPhysics`)."""
