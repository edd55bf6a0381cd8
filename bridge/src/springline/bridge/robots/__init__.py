"""Robot descriptions shipped as package data (URDF files), one per supported robot."""
