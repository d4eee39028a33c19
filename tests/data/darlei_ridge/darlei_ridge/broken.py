"""A plugin whose import fails, as a plugin with a missing dependency would."""

import darlei_ridge_missing_dependency  # noqa: F401
