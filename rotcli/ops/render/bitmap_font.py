"""A 5x7 bitmap font for the small labels in rendered pictures (pure numpy).

Labels are drawn into ``uint8`` RGB arrays ``(h, w, 3)`` in place; only
capitals, digits, space and a few marks exist (other characters are blank), which is all
"BEFORE ISO" or "EXPECTED" need, and no font file or text library is loaded.
"""

import numpy as np

# Each glyph is seven rows of five bits (bit 4 = leftmost column).
_FONT = {
    "A": (14, 17, 17, 31, 17, 17, 17),
    "B": (30, 17, 17, 30, 17, 17, 30),
    "C": (14, 17, 16, 16, 16, 17, 14),
    "D": (28, 18, 17, 17, 17, 18, 28),
    "E": (31, 16, 16, 30, 16, 16, 31),
    "F": (31, 16, 16, 30, 16, 16, 16),
    "G": (14, 17, 16, 23, 17, 17, 15),
    "H": (17, 17, 17, 31, 17, 17, 17),
    "I": (14, 4, 4, 4, 4, 4, 14),
    "J": (7, 2, 2, 2, 2, 18, 12),
    "K": (17, 18, 20, 24, 20, 18, 17),
    "L": (16, 16, 16, 16, 16, 16, 31),
    "M": (17, 27, 21, 21, 17, 17, 17),
    "N": (17, 17, 25, 21, 19, 17, 17),
    "O": (14, 17, 17, 17, 17, 17, 14),
    "P": (30, 17, 17, 30, 16, 16, 16),
    "Q": (14, 17, 17, 17, 21, 18, 13),
    "R": (30, 17, 17, 30, 20, 18, 17),
    "S": (15, 16, 16, 14, 1, 1, 30),
    "T": (31, 4, 4, 4, 4, 4, 4),
    "U": (17, 17, 17, 17, 17, 17, 14),
    "V": (17, 17, 17, 17, 17, 10, 4),
    "W": (17, 17, 17, 21, 21, 21, 10),
    "X": (17, 17, 10, 4, 10, 17, 17),
    "Y": (17, 17, 17, 10, 4, 4, 4),
    "Z": (31, 1, 2, 4, 8, 16, 31),
    "0": (14, 17, 19, 21, 25, 17, 14),
    "1": (4, 12, 4, 4, 4, 4, 14),
    "2": (14, 17, 1, 2, 4, 8, 31),
    "3": (31, 2, 4, 2, 1, 17, 14),
    "4": (2, 6, 10, 18, 31, 2, 2),
    "5": (31, 16, 30, 1, 1, 17, 14),
    "6": (6, 8, 16, 30, 17, 17, 14),
    "7": (31, 1, 2, 4, 8, 8, 8),
    "8": (14, 17, 17, 14, 17, 17, 14),
    "9": (14, 17, 17, 15, 1, 2, 12),
    ".": (0, 0, 0, 0, 0, 12, 12),
    "%": (24, 25, 2, 4, 8, 19, 3),
    "-": (0, 0, 0, 31, 0, 0, 0),
    " ": (0, 0, 0, 0, 0, 0, 0),
}


def text_mask(text, scale=1):
    """Boolean mask ``(7*scale, 6*len(text)*scale - scale)`` of ``text`` in the 5x7 font.

    Letters are upper-cased; characters without a glyph are blank.
    """
    glyphs = [_FONT.get(c, _FONT[" "]) for c in text.upper()]
    bits = np.array([[[(row >> (4 - col)) & 1 for col in range(5)] + [0] for row in g] for g in glyphs], dtype=bool)
    mask = np.concatenate(list(bits), axis=1)[:, :-1] if glyphs else np.zeros((7, 0), dtype=bool)
    return np.kron(mask, np.ones((scale, scale), dtype=bool))


def luminance(rgb):
    """Relative luminance (Rec. 709 weights) of an sRGB colour in [0, 1]."""
    return float(np.dot(rgb, (0.2126, 0.7152, 0.0722)))


def draw_label(rgb, text, background):
    """Draw ``text`` into the top-left corner of ``rgb`` (in place), contrasting with ``background``.

    The scale grows with the panel (1 below 256 px high, 2 up to 767, then 3);
    panels narrower than the text get no label.
    """
    height, width = rgb.shape[:2]
    scale = 1 + (height >= 256) + (height >= 768)
    mask = text_mask(text, scale)
    margin = 3 * scale
    if mask.shape[1] + 2 * margin > width or mask.shape[0] + 2 * margin > height:
        return
    ink = 40 if luminance(np.asarray(background)) > 0.5 else 220
    region = rgb[margin : margin + mask.shape[0], margin : margin + mask.shape[1]]
    region[mask] = ink
