"""What the test suite and the benchmarks both use to run grainlab locally: a throwaway stack
(stack.py), a study of finished cases with synthetic results (synthetic.py), a case's script run
directly in a YADE child (direct.py), and a headless browser over the dashboard (browser.py,
with the test extra's Selenium). Neither tests/ nor bench/ is imported from here."""
