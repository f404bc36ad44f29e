"""bearing-slam scenarios: scenario files, routes, the batch runner, scoring and reports."""
