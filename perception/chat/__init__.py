"""What the two chat clients (the VLM's and the commander's LLM) share about reaching a server.

The settings and their check (``perception.chat.settings``), one request and the retry loop
around it (``perception.chat.wire``), how a server refuses a field
(``perception.chat.refusals``) and the daemon threads a request runs on
(``perception.chat.workers``). Import from those modules; this package re-exports nothing.
"""
