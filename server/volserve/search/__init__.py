"""TF search (thesis ch. 3): the VDE metric, parameter spaces of the basis TFs, search algorithms, the evaluator."""
