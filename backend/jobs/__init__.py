"""Jobs: the status machine (state), the task functions (tasks), and the queue backends
(local worker processes in local.py, Celery in celery_app.py). The database is the source of
truth; a queue backend only says "look at job X" and can be rebuilt from the rows."""
