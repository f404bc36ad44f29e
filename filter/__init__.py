"""bearing-slam filters: the vision front-end, the standard and the Kwok-Rad modified particle filter."""
