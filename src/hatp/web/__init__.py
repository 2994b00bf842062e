"""The operator dashboard: FastAPI + WebSocket, a live Gantt of planned against executed, the
state, the event log, replans and command buttons (``hatp serve``, ``hatp run --dashboard``)."""
