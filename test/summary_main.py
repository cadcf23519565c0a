"""Runs the calling module's unittest cases and ends with the plain closing
line 'N passed, N failed' that CI counts; exits non-zero on any failure."""
import sys
import unittest


def run():
    sys.argv = sys.argv[:1]  # the test's own arguments were read already
    result = unittest.main(module="__main__", exit=False, verbosity=2).result
    failed = len(result.failures) + len(result.errors)
    print("%d passed, %d failed" % (result.testsRun - failed, failed))
    sys.exit(1 if failed else 0)
