"""Jobs: the status machine (state), the task functions (tasks), sweeps in chunks (chunks), the
reaper of lost workers' jobs (reaper), and the queue backends (local worker processes in
local.py with their wake-up channel in wakeup.py; Celery in celery_app.py + celery_tasks.py).
The database is the source of truth; a queue backend only says "look at job X" and can be
rebuilt from the rows."""
