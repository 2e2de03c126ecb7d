"""Reference baseline policies for sync_formation_env (the synchronous controller lands here)."""
