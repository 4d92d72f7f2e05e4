"""gesture package."""
