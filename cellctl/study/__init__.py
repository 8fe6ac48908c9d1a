"""`cellctl study`: paired virtual-time shifts under every policy, their limits and numbers."""
