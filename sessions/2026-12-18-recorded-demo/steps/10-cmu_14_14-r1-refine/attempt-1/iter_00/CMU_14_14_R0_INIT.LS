/PROG  CMU_14_14_R0_INIT
/ATTR
OWNER       = MNEDITOR;
COMMENT     = "move to start";
PROG_SIZE   = 0;
CREATE      = DATE 26-12-18  TIME 12:15:08;
MODIFIED    = DATE 26-12-18  TIME 12:15:08;
FILE_NAME   = ;
VERSION     = 0;
LINE_COUNT  = 3;
MEMORY_SIZE = 0;
PROTECT     = READ_WRITE;
TCD:  STACK_SIZE    = 0,
      TASK_PRIORITY = 50,
      TIME_SLICE    = 0,
      BUSY_LAMP_OFF = 0,
      ABORT_REQUEST = 0,
      PAUSE_REQUEST = 0;
DEFAULT_GROUP   = 1,*,*,*,*;
CONTROL_CODE    = 00000000 00000000;
/MN
   1:  UTOOL_NUM=1 ;
   2:  UFRAME_NUM=0 ;
   3:J P[1] 10% FINE ;
/POS
P[1]{
   GP1:
   UF : 0, UT : 1,
   J1=  -73.113110 deg,   J2=   29.147521 deg,   J3=  -32.851306 deg,
   J4=  137.953453 deg,   J5=  139.405832 deg,   J6=  -37.689887 deg
};
/END
