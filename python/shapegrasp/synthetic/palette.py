"""The colours of every rendered synthetic scene: objects and the two table styles.

:data:`PALETTE` is the object palette of the synthetic scenes: random piles of toys draw
their colours from it without replacement, and new generators should too. Piles placed from
contours default to :data:`CONTOUR_PILE_COLOURS` instead, because the scene benchmark's
pictures (and so their segmentation and the published timings and accuracies) were made
with those eight colours. Colours are RGB triples of ints in 0..255.
"""

from __future__ import annotations

__all__ = ["PALETTE", "CONTOUR_PILE_COLOURS", "BACKGROUND", "PLAIN_BACKGROUND", "colour_cycle"]

#: Flat object colours (RGB), saturated and far from each other and from the tables.
PALETTE: tuple[tuple[int, int, int], ...] = (
    (205, 35, 35),  # red
    (35, 150, 60),  # green
    (40, 70, 205),  # blue
    (235, 205, 30),  # yellow
    (145, 50, 175),  # purple
    (30, 185, 200),  # cyan
    (225, 60, 160),  # magenta
    (245, 130, 20),  # orange
    (25, 25, 30),  # black
    (120, 200, 40),  # lime
)

#: Default colours of :func:`~shapegrasp.synthetic.pile_from_contours`, cycled in list order.
CONTOUR_PILE_COLOURS: tuple[tuple[int, int, int], ...] = (
    (200, 40, 40),
    (40, 90, 200),
    (40, 150, 60),
    (230, 170, 20),
    (140, 50, 160),
    (20, 160, 170),
    (230, 110, 30),
    (90, 60, 40),
)

#: Mean colour (RGB) of the wood-grain table (``table="wood"``).
BACKGROUND: tuple[int, int, int] = (200, 190, 172)
#: Colour (RGB) of the plain, lightly textured table (``table="plain"``): grey-beige.
PLAIN_BACKGROUND: tuple[int, int, int] = (205, 200, 188)


def colour_cycle(
    n: int, colours: tuple[tuple[int, int, int], ...] = PALETTE
) -> list[tuple[int, int, int]]:
    """The first `n` colours of `colours`, repeated as often as needed.

    Examples
    --------
    >>> colour_cycle(3, ((1, 2, 3), (4, 5, 6)))
    [(1, 2, 3), (4, 5, 6), (1, 2, 3)]
    """
    return [colours[k % len(colours)] for k in range(n)]
