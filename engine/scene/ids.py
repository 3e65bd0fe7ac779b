"""Node ids: spark-dsg's NodeSymbol encoding (a category letter above a 56-bit index) and its text.

Light on purpose: the faces write ids (``p(62856)``) without loading spark-dsg, so this module
imports nothing; reading an id from text, with the scene's errors, is engine.scene.dsg's.
"""

from __future__ import annotations

INDEX_BITS = 56
INDEX_MASK = (1 << INDEX_BITS) - 1


def symbol(node_id: int) -> str:
    """The NodeSymbol text of an id, as spark-dsg and the console write it.

    >>> symbol(8070450532247991688)
    'p(62856)'
    """
    return f"{chr(node_id >> INDEX_BITS)}({node_id & INDEX_MASK})"


def make_symbol(category: str, index: int) -> int:
    """The id of the NodeSymbol with this category letter and index.

    >>> make_symbol("p", 62856)
    8070450532247991688
    """
    return (ord(category) << INDEX_BITS) | index
