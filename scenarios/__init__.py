"""bearing-slam scenarios: scenario files, routes, the batch runner, scoring and reports."""

import envs  # noqa: F401  (importing scenarios registers the BearingSlam/<Name>-v0 ids too)
