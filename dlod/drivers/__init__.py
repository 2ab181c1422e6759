"""Device drivers; each folder has a pure codec.py and an asyncio driver.py."""
