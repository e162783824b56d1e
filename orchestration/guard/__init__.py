"""Guards around a run: the crash guard, the watchdog, bounded archives and documented limits."""
