"""The browser view (`springline view`): a Problem and its Reproduction drawn with viser.

`load` reads the file, `geometry` maps d-dimensional rows and balls into the 3-D scene,
`figures` holds the colour scale, colour bar and p*(u) chart (numpy and viser only),
`solving` the solve and family (forked, overlapping viser's start), `app` the scene and GUI.
"""
