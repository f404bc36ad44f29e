"""bearing-slam environments: a pymunk indoor world seen through a pyrender camera strip."""
