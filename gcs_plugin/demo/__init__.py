"""`dronepaint demo`: the whole system with no hardware and no camera (`show`), played by a
virtual operator (`virtual_operator`), configured by `config`, measured in `report`.

May import every room except `cli`; nothing but `cli` imports it.
"""
