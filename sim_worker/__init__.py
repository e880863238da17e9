"""The simulated factory: object world, hybrid robot in MuJoCo, task executors, worker loop."""
