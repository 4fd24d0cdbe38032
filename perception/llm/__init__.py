"""The language model wing: the tool-call client, the reader of its replies, the whitelist that judges them.

Import from the module that defines a name (``perception.llm.client.ToolCallClient``,
``perception.llm.whitelist.ToolWhitelist``, ...); this package re-exports nothing. Its
modules log under ``perception.llm`` (a refused tool call is a warning there).
"""
