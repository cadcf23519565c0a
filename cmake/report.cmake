# Issue 6 (report): Python tools and their tests; included at the end of CMakeLists.txt.
