"""`dronepaint demo`: the whole system with no hardware and no camera (`show`).

May import every room except `cli`; nothing but `cli` imports it.
"""
