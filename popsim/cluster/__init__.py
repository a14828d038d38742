"""Scale-out with Dask: the client side (client.py), the worker's task (worker.py) and the
dataset of partitions a run writes (dataset.py)."""
