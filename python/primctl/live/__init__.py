"""The live system: replaying recordings on LCM, and the controller that runs the engine process (primd)."""
