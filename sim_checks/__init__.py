"""sim_checks: load a built asset in MuJoCo and PyBullet, drive it, compare with the observations."""
