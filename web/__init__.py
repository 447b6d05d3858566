"""fleetsync package."""
