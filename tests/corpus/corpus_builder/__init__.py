"""The bad-input corpus generator's parts (run through tests/corpus/make_corpus.py).

- `registry`: a case, the corpus being built (cases and their files) and the command lines;
- `signals`, `mcap_files`, `robot_files`: the numbers, the MCAP/ROS bags and the robot files
  the cases are made from;
- `cases_*`: one module per family of cases, each adding its cases in manifest order;
- `manifest`: every family in order, the ``cases.toml`` text and the expected files.
"""
