"""The live system: replaying recordings on LCM (replay), recording the bus to MCAP (recorder), and the
controller that runs the engine process (primd) with the configuration it writes for it (engine_config). What
is replayed is opened by primctl.sources."""
