"""Motion models, one module per family (kinematics, coordinated_turn, quaternion, …)."""
