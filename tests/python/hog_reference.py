"""Reference HoG from scikit-image, for the Rust test `features::hog::tests`.

Usage: python hog_reference.py IMAGE.npy ORIENTATIONS CELL_ROWS CELL_COLS BLOCK_ROWS BLOCK_COLS

Reads a 2-D float64 image saved as .npy (written by the Rust test), runs
skimage.feature.hog(image, orientations, pixels_per_cell=(CELL_ROWS, CELL_COLS),
cells_per_block=(BLOCK_ROWS, BLOCK_COLS), block_norm='L2-Hys',
feature_vector=True) and prints the feature vector as a JSON list on stdout
(floats in repr form, so they round-trip exactly). Prints the scikit-image
version on stderr.
"""

import json
import sys

import numpy as np
import skimage
from skimage.feature import hog


def main(argv):
    if len(argv) != 7:
        sys.exit(__doc__)
    image = np.load(argv[1])
    if image.ndim != 2 or image.dtype != np.float64:
        sys.exit(f"expected a 2-D float64 image, got {image.dtype} {image.shape}")
    orientations, cell_rows, cell_cols, block_rows, block_cols = map(int, argv[2:])
    features = hog(
        image,
        orientations=orientations,
        pixels_per_cell=(cell_rows, cell_cols),
        cells_per_block=(block_rows, block_cols),
        block_norm="L2-Hys",
        feature_vector=True,
    )
    print(f"scikit-image {skimage.__version__}", file=sys.stderr)
    json.dump([float(v) for v in features], sys.stdout)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main(sys.argv)
