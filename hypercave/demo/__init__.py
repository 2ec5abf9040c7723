"""`hypercave demo`: the tour of both papers' scenes through the whole pipeline.

`scenes` holds the tour (one server configuration per scene), `tour` runs it (headless with
pictures, or in a window), `pictures` makes the contact sheet and the animation.
"""
