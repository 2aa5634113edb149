#!/usr/bin/env python3
"""Advance widths of strings in a TrueType font, measured by FreeType through Pillow.

Used by lp's text tests (src/plot/font.rs) as a reference independent of lp's own
font code (ab_glyph): prints {"raqm": [...] or null, "basic": [...], "freetype"}
with ImageFont.getlength of each string at SIZE pixels per em.

"raqm" is Pillow's default layout when it has libraqm: HarfBuzz shaping over
FreeType's unhinted advances (in 1/64 pixel) with the font's GPOS kerning; it is
the reference lp's widths are compared with. "basic" (FreeType alone) is printed
for information only: it rounds every advance to whole pixels (hinting), and
Pillow adds its kerning in units 64 times too small, so it is not comparable.

Usage: font_metrics.py FONT.ttf SIZE STRING...
"""
import json
import sys

from PIL import ImageFont, features


def widths(path, size, strings, engine):
    font = ImageFont.truetype(path, size, layout_engine=engine)
    return [font.getlength(s) for s in strings]


def main():
    path, size, strings = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
    basic = widths(path, size, strings, ImageFont.Layout.BASIC)
    raqm = widths(path, size, strings, ImageFont.Layout.RAQM) if features.check("raqm") else None
    print(json.dumps({"basic": basic, "raqm": raqm, "freetype": features.version("freetype2")}))


if __name__ == "__main__":
    main()
