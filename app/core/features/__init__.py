"""Rectangle features (Iqbal 2014, chapter 3): per-pixel filter and surface maps, strip histograms, VFH."""
