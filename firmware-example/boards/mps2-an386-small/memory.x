/* QEMU mps2-an386 laid out as a small part, the STM32F103 class (64 KiB of flash, 20 KiB of
   RAM): the same origins as mps2-an386, so QEMU runs it, and a firmware that outgrows the part
   fails to link. (A real STM32F103 has its flash at 0x08000000: its own memory.x.) */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 64K
  RAM   : ORIGIN = 0x20000000, LENGTH = 20K
}
