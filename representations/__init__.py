"""Windowing of recordings and the paper's representations (STFT, STT, RT, LSTM layout)."""
