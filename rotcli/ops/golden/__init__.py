"""Checking pictures: image comparison, golden baselines, triptychs, the render batch and its reports."""
