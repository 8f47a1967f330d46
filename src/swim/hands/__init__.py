"""Hands: the hand-object detection schema and readers, skin masks, homographies, contact and waypoint extraction."""
