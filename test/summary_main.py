"""Runs the calling module's unittest cases and ends with the plain closing
line 'N passed, N failed' that CI counts; exits non-zero unless every test ran
and passed.

Only a test that ran and succeeded counts as passed.  A skipped test (also a
whole class skipped in setUpClass), an expected failure, an unexpected success,
an error (also in setUpClass / setUpModule) and a failure all count as failed,
and so does a run of zero tests: a check that did not run guards nothing."""
import sys
import unittest


class CountingResult(unittest.TextTestResult):
    """Counts the tests that ran and passed; everything else is in the lists of
    unittest.TestResult (failures, errors, skipped, expectedFailures,
    unexpectedSuccesses)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.passed = 0

    def addSuccess(self, test):
        super().addSuccess(test)
        self.passed += 1


def count(result):
    """(passed, failed, reasons) of a finished CountingResult."""
    reasons = []
    failed = 0
    for what, items in (("failed", result.failures), ("error", result.errors), ("skipped", result.skipped),
                        ("expected failure", result.expectedFailures),
                        ("unexpected success", result.unexpectedSuccesses)):
        failed += len(items)
        for item in items:
            test = item[0] if isinstance(item, tuple) else item
            reasons.append("%s: %s" % (what, test))
    if result.passed + failed == 0:
        failed = 1
        reasons.append("no test ran")
    return result.passed, failed, reasons


def run_suite(suite):
    """Runs suite (unittest's report on stderr, as unittest.main does), prints why
    each test did not pass and the closing line on stdout; returns the exit status."""
    result = unittest.TextTestRunner(verbosity=2, resultclass=CountingResult).run(suite)
    sys.stderr.flush()
    passed, failed, reasons = count(result)
    for r in reasons:
        print("NOT PASSED: %s" % r)
    print("%d passed, %d failed" % (passed, failed))
    sys.stdout.flush()
    return 0 if failed == 0 else 1


def run(module="__main__"):
    """Every TestCase of module (the calling script by default); exits with run_suite's status."""
    sys.argv = sys.argv[:1]  # the test's own arguments were read already
    suite = unittest.defaultTestLoader.loadTestsFromModule(sys.modules[module])
    sys.exit(run_suite(suite))
