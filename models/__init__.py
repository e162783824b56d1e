"""Physics and control laws of kneecosim (no FMI here). Equations cite docs/physics.md."""
