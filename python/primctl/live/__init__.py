"""The live system: replaying recordings on LCM, and the controller that runs the engine process (primd) with the
configuration it writes for it (engine_config)."""
