"""Physics and control laws of kneecosim (no FMI here). Equations cite ../shared/MODELS.md."""
