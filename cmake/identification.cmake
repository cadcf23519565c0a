# Flexible machine trials and frequency-response identification (seed 001).
# Included at the end of CMakeLists.txt.
