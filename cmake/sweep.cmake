# Issue 6 (sweep): Python tools and their tests; included at the end of CMakeLists.txt.
