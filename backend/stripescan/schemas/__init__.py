"""The workstation's wire models (pydantic), one module per resource: what the HTTP
API takes and answers, and what the websocket messages carry. The service builds them
and the API declares them; neither FastAPI nor a device is imported here."""
