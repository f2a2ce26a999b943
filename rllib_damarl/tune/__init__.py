"""Ray Tune glue above the algorithms: registering the trainables (``registration``), the YAML
experiment files (``experiment_file``) and the tuned examples (``tuned_examples``), Tune's result
rows (``result_rows``), stop conditions (``stop_conditions``) and the ``damarl train`` callbacks
(``callbacks``)."""
