"""The process-graph harness: the simulator, navigator (or baseline) and dagger_expert started as
separate ROS processes (stack), their parameters (params), and episodes driven through them
(runner). Used by evaluation and by DAgger collection; imports nothing of either."""
