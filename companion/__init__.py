"""companion: the asyncio avoidance daemon (see issue: companion daemon)."""
