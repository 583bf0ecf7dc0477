"""Sensor models: what a real Kinect, stereo camera or colour camera would deliver
for a clean rendering (paper §III-B, C; DESIGN "Sensor facts")."""

__all__: list[str] = []
