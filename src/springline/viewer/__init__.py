"""The browser view (`springline view`): a Problem and its Reproduction drawn with viser.

`load` reads the file, `geometry` maps d-dimensional rows and balls into the 3-D scene,
`figures` renders the colour bar and p*(u) with matplotlib, `app` builds the scene and GUI.
"""
