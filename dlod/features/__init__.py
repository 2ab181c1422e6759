"""Feature extraction: 1-D vision features (mask, base points, l a p g u) and F/T features."""
