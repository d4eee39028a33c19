"""The values that cross parts: a training job, its result, the behaviour descriptor's stored
form, and the registries every kind of extension is looked up in. This package sits below every
other part and imports none of them but `darlei.config` and `darlei.errors` (docs/architecture.md).
"""
